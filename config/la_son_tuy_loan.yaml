# Case study of the paper (section 3.1): La Son - Tuy Loan expressway bridge, Central Vietnam.
# One 33 m simply supported span (5 prestressed I girders, 12 m wide) with 6 m reinforced
# concrete approach slabs on a compacted embankment, crossed by one HL93 truck at 100 km/h.
# ROS 2 params-file form; SI units (m, s, kg, N, Pa).
/**:
  ros__parameters:
    deck:
      span: 33.0            # m
      area: 6.193           # m^2 (paper Table 1)
      inertia: 2.333        # m^4
      modulus: 3.298e+10     # Pa
      density: 2450.0       # kg/m^3
      n_elements: 40
    slab:
      length: 6.0           # m (0: no approach slab)
      thickness: 0.2        # m
      width: 12.0           # m
      modulus: 3.298e+10     # Pa (same concrete as the deck; the paper gives none)
      density: 2450.0       # kg/m^3
      poisson: 0.2
      n_elements: 12
      theory: euler         # or timoshenko
    soil:
      modulus: 1.0e+8        # Pa, E_s
      poisson: 0.3
      density: 2000.0       # kg/m^3
      depth: 1.0            # m, layer moving with the slab (m_f = b rho_s H / 3)
      mapping: vesic        # vesic | vlasov | direct
      shear_stiffness: 1.0e+7  # N, k_s (paper section 3.1)
    profile:
      kind: flat
    solver:
      dt: 0.001             # s
      free_vibration: 1.0   # s after the last axle leaves the deck
      coupling: block       # block (one exchange per 20 steps) | staggered | iterated
      patch_length: 0.0     # m, tyre-patch filter (0: point contact)
    vehicles:
      names: [hl93]
      hl93:
        preset: hl93
        speed: 27.777777777777778   # m/s = 100 km/h
        entry_time: 0.0
        direction: 1
        start_gap: 5.0      # m of rigid road before slab 1
