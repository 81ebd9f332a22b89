"""Other interfaces to the carry env: the goal-conditioned HER view and the PettingZoo two-agent view."""
