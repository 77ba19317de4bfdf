"""Networks: layers with one set of weights per UAV, the contract's rules on torch tensors, policy pieces."""
