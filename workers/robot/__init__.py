"""Robot retargeting and feasibility: a Franka Panda in robosuite's Lift scene (MuJoCo)."""
