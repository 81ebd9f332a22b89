# The constraint ablation: both arms' joint rates, no projection (the grasp usually breaks).
action_mode: free
