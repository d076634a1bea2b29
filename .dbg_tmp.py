import time, numpy as np, torch
from locojump.reference.transition import *
import locojump.reference.transition_batched as tb
cfg=TransitionConfig()
rng=np.random.default_rng(0)
n=2000
S0=np.stack([np.zeros(n),rng.uniform(.25,.34,n),rng.uniform(0,1.5,n),rng.uniform(-1.5,-.3,n)],1)
SD=np.stack([rng.uniform(.1,.6,n),np.full(n,.30),rng.uniform(0,1.2,n),np.zeros(n)],1)
orig=tb.project_onto_polytope
bad=[]
def wrap(C,r,**k):
    y,ok=orig(C,r,**k)
    if (~ok).any(): bad.append(r[~ok])
    return y,ok
tb.project_onto_polytope=wrap
sol=tb.solve_transitions_batched(torch.tensor(S0),torch.tensor(SD),cfg)
R=torch.cat(bad); print(R.shape)
ops=tb._operators(3,41,'cpu',torch.float64)
from scipy.optimize import minimize
for r in R[-5:]:
    r=r.numpy(); C=ops.C.numpy()
    res=minimize(lambda y:y@y, np.zeros(2), constraints=[{'type':'ineq','fun':lambda y: r-C@y}],method='SLSQP')
    print(res.success, res.x, (C@res.x-r).max(), r.min())
# run ipm with iteration trace on the last
import math
y,ok=orig(ops.C,R[-5:],max_iter=200); print(ok,y)
torch.save(R,".R_tmp.pt"); print("----")
Rr=R[-5:]
for it in [10,15,20,30,60]:
    y,ok=orig(ops.C,Rr,max_iter=it,tol=1e-9); print(it, ok.tolist(), y[2].tolist())
print(Rr.abs().amax(-1))
