"""DCM footstep planning (dissertation chapter 3)."""
