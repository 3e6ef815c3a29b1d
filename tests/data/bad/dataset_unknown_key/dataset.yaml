sign_convention: rebound-positive
sign_conventoin: compression-positive
