# Plant check: the humanoid on its soles under a temporary joint PD hold (not the paper's
# controller), nominal LuGre friction. Stands for 5 s; metrics give contact forces vs m g.
name: humanoid_stand_check
duration: 5.0
random_seed: 0
plant:
  robot: reemc_c
  friction_scale: 1.0
controller:
  kind: joint_pd_hold
  rate_hz: 200.0
