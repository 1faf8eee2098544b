"""The planar Segway on a track (``Segway-v0`` and its tasks): task, step, env, batch, kernels, rendering."""
