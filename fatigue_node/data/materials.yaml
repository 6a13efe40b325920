# Bundled materials for fatigue_node.materials (SI units: Pa, dimensionless exponents).
# A user material file has the same keys for one material (a mapping with `name`), or a
# mapping `materials: {NAME: {...}}` like this one.
materials:
  AISI1040:
    description: AISI 1040 steel, thesis Table 5-1 (strain-life constants; Kf = 1)
    ultimate_strength: 931.0e+6            # Su [Pa]
    fatigue_strength_coefficient: 1240.0e+6  # sigma'_f [Pa]
    fatigue_strength_exponent: -0.07      # b [-]
    youngs_modulus: 200.0e+9               # E [Pa]
    cyclic_strength_coefficient: 1434.0e+6 # K' [Pa]
    cyclic_strain_hardening_exponent: 0.14  # n' [-]
    fatigue_ductility_coefficient: 0.66   # eps'_f [-]
    fatigue_ductility_exponent: -0.69     # c [-]
