columns: [Weg, Kraft]
