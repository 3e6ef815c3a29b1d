sign_convention: tension-positive
