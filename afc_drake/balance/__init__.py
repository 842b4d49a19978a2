"""Balance: the CoM reference, the centroidal PD with the contact-wrench distribution, the TSID."""
