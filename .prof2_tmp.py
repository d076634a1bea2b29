import time, numpy as np, torch, cProfile, pstats
from locojump.reference.transition import *
import locojump.reference.transition_batched as tb
cfg=TransitionConfig()
rng=np.random.default_rng(0)
n=10000
S0=np.stack([np.zeros(n),rng.uniform(.25,.34,n),rng.uniform(0,1.5,n),rng.uniform(-1.5,-.3,n)],1)
SD=np.stack([rng.uniform(.1,.6,n),np.full(n,.30),rng.uniform(0,1.2,n),np.zeros(n)],1)
a,b=torch.tensor(S0),torch.tensor(SD)
cProfile.run("tb.solve_transitions_batched(a,b,cfg)",".pstat_tmp")
pstats.Stats(".pstat_tmp").sort_stats("tottime").print_stats(15)
