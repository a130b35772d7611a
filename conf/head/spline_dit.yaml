# The paper's Spline-DiT: flow matching over B-spline control points (the loss comes from the `loss` group).
_target_: dynfly.heads.SplineDiTHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
n_ctrl: 8
degree: auto            # min(3, n_ctrl - 1): cubic
hidden_dim: ${size.hidden_dim}
depth: ${size.depth}
heads: ${size.heads}
mlp_ratio: 4.0
dropout: 0.0
steps: 10               # sampler steps at inference
solver: euler           # euler | midpoint | heun
conditioning: add       # add (the paper's) | adaln (DiT adaLN-Zero)
fit_method: pinv        # pseudo-labels: pinv (minimum norm) | ridge | smooth
fit_weight: 1.0e-3      # regularisation weight of ridge / smooth
# the inference fast paths follow the primary config's `inference` node (see train.yaml) unless set here
inference_dtype: ${oc.select:inference.dtype,float32}  # float32 | bfloat16 (a bf16 weight copy for generate)
# (on AVX-512 CPUs generate's encoder blocks run as fused native calls; DYNFLY_NATIVE=0 in the environment turns them off)
cuda_graph: ${oc.select:inference.cuda_graph,false}  # replay the whole sampler as one CUDA graph on CUDA inputs
torch_compile: ${oc.select:inference.torch_compile,false}  # torch.compile the sampler loop (~1 min per batch shape on a CPU)
time_scale: 1000.0      # tau in [0, 1] is scaled by this before the sinusoidal embedding
