columns:
  Weg: stroke_length
