# Learning hyper-parameters (the offline stage and the online core). Units: seconds, samples.
network:
  hidden: [40, 40]           # the paper's network: two hidden layers of 40
  activation: relu           # relu (the paper's, as Finn et al.) or tanh
maml:
  alpha: 0.01                # inner (adaptation) step size, standardized units
  beta: 0.001                # outer (meta) Adam learning rate
  inner_steps: 10            # gradient steps in the inner loop while meta-training
  adapt_steps: 10            # gradient steps when adapting in flight (K samples)
  first_order: false         # second order by default
  meta_batch: 10             # tasks per meta-iteration
  support: 20                # K: the paper's K = 20 samples (consecutive, as in flight)
  query: 40                  # query samples per task, from later in the same flight...
  query_span: 60             # ...within this many steps after the support (3 s): an adaptation
                             # serves until the monitor asks for the next one
  iterations: 3000
  grad_clip: 10.0            # second-order MAML diverged without clipping in a calibration study
  first_probability: 0.5     # share of episodes adapting on a flight's first K samples (as in flight)
  init: pretrain             # random, or start from the multi-task pretrained network
closed_form:
  lambda_init: 1.0           # ridge regularizer (meta-learned, log-parametrized)
pretrain:                    # the multi-task baseline: the same network fit to all tasks at once
  iterations: 3000
  batch: 256
  lr: 0.001
prune:
  window: 2000               # samples of history kept for relearning
seed: 0
