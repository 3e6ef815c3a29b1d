sign_convention: rebound-positive
force: damping
synthetic: true
