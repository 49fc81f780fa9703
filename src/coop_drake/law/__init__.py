"""The adaptive cooperative control law of Sections 3–4 (eqs. 29–47), without Drake.

* ``reference_law`` — the law as plain numpy functions: the reference.
* ``compiled_law`` — the same law compiled (:class:`CompiledControlLaw`): what the
  controller runs; its numba kernels are in ``measurement_kernels`` (the state-only
  half) and ``law_kernels`` (the time-dependent half).
* ``gains`` — the validated gains (K_r, K_o, Γ⁻¹, K_f, μ, M_h, F_I,d, γ).
* ``gain_design`` — default damping K_r, K_o from inertia and the plant step, and
  the explicit-step bound h·λ_max(M⁻¹K) < 2 they meet.
* ``weighting`` — w_t and λ_t of eqs. (36)–(47).

Imports the layers below it (numerics, geometry, dynamics); no pydrake.
"""
