import time, numpy as np, torch
from locojump.reference.transition import *
from locojump.reference.transition import _path_values, _unpack
from locojump.reference.transition_batched import *
cfg=TransitionConfig()
rng=np.random.default_rng(0)
n=200
S0=np.stack([np.zeros(n),rng.uniform(.25,.34,n),rng.uniform(0,1.5,n),rng.uniform(-1.5,-.3,n)],1)
SD=np.stack([rng.uniform(.1,.6,n),np.full(n,.30),rng.uniform(0,1.2,n),np.zeros(n)],1)
for a,b in list(zip(S0,SD))[:40]:
    s=solve_transition(a,b,cfg)
    t=np.linspace(0,s.t_f,401); p,v,acc=s.sample(t)
    F=acc[:,1]+9.81
    print(np.round(a,2),np.round(b,2),"tf %.3f cost %.1f zmin %.3f zmax %.3f Fzmin %.3f"%(s.t_f,s.cost,p[:,1].min(),p[:,1].max(),F.min()))
inf=torch.tensor([[0,.3,0,0],[0,.3,0,0],[0,.3,1,-1]],dtype=torch.float64); infd=torch.tensor([[.2,.2,0,-3.],[0.2,0.6,0,0],[.3,.3,0,0]],dtype=torch.float64)
b=solve_transitions_batched(inf,infd,cfg); print(b.feasible,b.cost,b.t_f)
for B in [1,100,1000,10000]:
    i=rng.integers(0,n,B); a=torch.tensor(S0[i]); d=torch.tensor(SD[i])
    t=time.time(); solve_transitions_batched(a,d,cfg); print(B,time.time()-t)
