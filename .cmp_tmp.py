import time, numpy as np, torch, sys
from locojump.reference.transition import *
from locojump.reference.transition_batched import *
deg=int(sys.argv[1]) if len(sys.argv)>1 else 3
cfg=TransitionConfig(degree=deg)
rng=np.random.default_rng(0)
n=200
S0=np.stack([np.zeros(n),rng.uniform(.25,.34,n),rng.uniform(0,1.5,n),rng.uniform(-1.5,-.3,n)],1)
SD=np.stack([rng.uniform(.1,.6,n),np.full(n,.30),rng.uniform(0,1.2,n),np.zeros(n)],1)
t=time.time(); bs=solve_transitions_batched(torch.tensor(S0),torch.tensor(SD),cfg); print("torch",time.time()-t, bs.feasible.all())
t=time.time(); sols=[solve_transition(a,b,cfg) for a,b in zip(S0,SD)]; print("casadi",(time.time()-t)/n)
c=np.array([s.cost for s in sols]); tf=np.array([s.t_f for s in sols])
rel=np.abs(bs.cost.numpy()-c)/c; dt=np.abs(bs.t_f.numpy()-tf)
print("rel max",rel.max(),"dt max",dt.max(), np.argmax(rel))
print("tf range",tf.min(),tf.max())
# active
from locojump.reference.transition import min_norm_coeffs,_worst_violation
act=0
for s,a,b in zip(sols,S0,SD):
  d,_=min_norm_coeffs(a,b,s.t_f,deg)
  act+= _worst_violation(d,s.t_f,a,cfg)>1e-9
print("active",act)
