# One named float array, row-major, with an optional validity mask over its leading axes.
string name                   # e.g. "roads", "crosswalks", "route_lanes", "agents_history"
uint32[] shape
float32[] data                # prod(shape) values
uint32[] mask_shape           # empty when the tensor has no mask
uint8[] mask                  # prod(mask_shape) values, 1 = valid
