algorithm:
  clip_param: 0.2
  desired_kl: 0.01
  entropy_coef: 0.0
  gamma: 0.99
  lam: 0.95
  learning_rate: 0.001
  max_grad_norm: 1.0
  num_learning_epochs: 5
  num_mini_batches: 4
  schedule: adaptive
  use_clipped_value_loss: true
  value_loss_coef: 1.0
policy:
  activation: elu
  actor_hidden_dims:
  - 512
  - 256
  - 128
  critic_hidden_dims:
  - 512
  - 256
  - 128
  init_std: 0.1
  obs_normalization: true
  zero_init_last_layer: true
runner:
  check_for_nan: true
  experiment_name: s23_ft408_r3_rest
  init_at_random_ep_len: true
  logger: tensorboard
  max_iterations: 1500
  max_iterations_cpu: 30
  num_steps_per_env: 24
  run_name: ''
  save_interval: 20
seed: 3
