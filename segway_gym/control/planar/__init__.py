"""Control of the planar Segway: LQR and its delay-aware and filtered forms (LQG), the PD controller, the
evaluation on fixed episodes, the region of attraction, the robustness suite, and their tables and plots."""
