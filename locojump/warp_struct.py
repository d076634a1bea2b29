"""Warp structs that view a torch object's tensors, field by field.

A kernel that reads many arrays of one torch object (the tracker, a gait clock) takes them as one
`@wp.struct` whose fields are named as that object's attributes: the kernel's signature then names the
objects it works on rather than each of their arrays, and the launch cannot pass two arrays in the wrong
order. `struct_view` fills such a struct. Tensors are viewed, not copied (shared memory), so in-place
torch writes and kernel writes see each other, and a captured graph stays valid as long as the tensors
are never rebound; scalar fields are copied, so they must be constants of the object.
"""

from __future__ import annotations

from typing import Any

import torch
import warp as wp


def struct_view(struct: Any, source: object) -> Any:
    """An instance of the Warp struct type `struct` whose every field `name` holds `source.name`: a Warp
    view of it where it is a tensor, the `struct_view` of it where the field is itself a struct, its value
    where it is a scalar. Warp checks each value against the field's type (an array's dtype and number of
    dimensions too), so a tensor of the wrong kind fails here rather than in the kernel."""
    out = struct()
    for name in struct.vars:
        value = getattr(source, name)
        field = struct.vars[name].type
        if isinstance(field, type(struct)):     # a nested struct views the attribute's own tensors
            value = struct_view(field, value)
        elif isinstance(value, torch.Tensor):
            value = wp.from_torch(value)
        setattr(out, name, value)
    return out
