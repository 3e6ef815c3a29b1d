synthetic: true
columns:
  Zeit: time
  Weg: displacement
  Geschw: velocity
  Kraft [N]: force
