import time, numpy as np, torch, cProfile, pstats
from locojump.reference.transition import *
import locojump.reference.transition_batched as tb
cfg=TransitionConfig()
rng=np.random.default_rng(0)
n=2000
S0=np.stack([np.zeros(n),rng.uniform(.25,.34,n),rng.uniform(0,1.5,n),rng.uniform(-1.5,-.3,n)],1)
SD=np.stack([rng.uniform(.1,.6,n),np.full(n,.30),rng.uniform(0,1.2,n),np.zeros(n)],1)
orig=tb.project_onto_polytope
stats=[]
def wrap(C,r,**k):
    t=time.time(); y,ok=orig(C,r,**k); stats.append((r.shape[0], ok.float().mean().item(), time.time()-t)); return y,ok
tb.project_onto_polytope=wrap
t=time.time(); tb.solve_transitions_batched(torch.tensor(S0),torch.tensor(SD),cfg); print(time.time()-t)
for s in stats[:40]: print(s)
print(sum(s[2] for s in stats), len(stats))
