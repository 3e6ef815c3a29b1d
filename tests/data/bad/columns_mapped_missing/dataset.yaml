columns:
  Kraft: force
