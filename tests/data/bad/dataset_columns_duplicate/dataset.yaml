columns:
  Weg: displacement
  Hub: displacement
