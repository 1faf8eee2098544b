"""The two-wheeled Segway on a floor (``SegwayTurn-v0``, ``SegwayPath-v0``): task, step, paths, env, batch,
kernels, rendering."""
