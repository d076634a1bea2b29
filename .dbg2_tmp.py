import torch, math
import locojump.reference.transition_batched as tb
exec(open('.dbg_tmp.py').read().split("orig=tb.project")[0])
ops=tb._operators(3,41,'cpu',torch.float64)
ops=tb._operators(3,41,'cpu',torch.float64)
sol=None
import numpy as np
torch.save(None,'/dev/null')
