"""HZD layer: Bézier polynomials, the state-based phase variable and virtual constraints."""
