# Truck presets, to be combined with a bridge file:
#   vbi-twin crossing --config config/la_son_tuy_loan.yaml --config config/trucks.yaml \
#       --set 'vehicles.names=[hl93,platoon_2]'
# Each entry is a vehicle in the vehicles block; 'names' selects which ones cross.
/**:
  ros__parameters:
    vehicles:
      names: [hl93]
      hl93:                  # AASHTO HL93 design truck as three sprung masses (paper Table 3)
        preset: hl93
        speed: 27.777777777777778
      platoon_2:
        preset: hl93
        speed: 27.777777777777778
        entry_time: 1.0
      moving_force_hl93:     # the same axle loads without interaction
        preset: moving_force
        speed: 27.777777777777778
        axles:
          offset: [0.0, 4.3, 8.6]
          body_mass: [2612.0, 14038.5, 14038.5]
          wheel_mass: [490.0, 808.0, 653.0]
          stiffness: [242604.0, 1903172.0, 1969034.0]
          damping: [2190.0, 7882.0, 7182.0]
      two_axle_truck:        # a lighter two-axle truck (illustrative)
        preset: custom
        speed: 22.22222222222222
        axles:
          offset: [0.0, 4.5]
          body_mass: [3000.0, 7000.0]
          wheel_mass: [400.0, 700.0]
          stiffness: [300000.0, 900000.0]
          damping: [3000.0, 6000.0]
