synthetic: maybe
