sign_convention: [rebound
