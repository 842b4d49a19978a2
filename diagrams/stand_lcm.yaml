# humanoid_stand_check.yaml over LCM: the same plant and joint PD hold, the controller in its
# own process (afc-lcm-controller) and the robot in another (afc-lcm-robot), lock-step.
name: stand_lcm
duration: 5.0
random_seed: 0
plant:
  robot: reemc_c
  friction_scale: 1.0
controller:
  kind: joint_pd_hold
  rate_hz: 200.0
lcm:
  url: "udpm://239.255.76.67:7667?ttl=0"
  lockstep: true
