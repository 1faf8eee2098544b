"""Control of the two-wheeled Segway: LQR on its linearisation, pure pursuit along a path, the evaluation on
fixed episodes and the two-wheeled robustness suite."""
