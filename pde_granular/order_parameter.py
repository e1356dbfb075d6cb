"""Order-parameter model (placeholder)."""
class OrderParameterPDE: pass
