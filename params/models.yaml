# The shipped models (params/models/NAME/) and how each is made:
#   companion models rebuild [--only NAME,...]
# Each entry: the dataset spec it is trained on, the FC profile its data is flown with, the
# feature set and the training mode. Seeds come from the dataset spec and params/learning.yaml.
models:
  # The paper's method: its 6-D features, MAML (gradient adaptation), its two training sets.
  - {name: paper-table1-pd,  dataset: params/datasets/paper-table1.yaml,  fc: pd,  features: paper, mode: gradient}
  - {name: paper-table1-px4, dataset: params/datasets/paper-table1.yaml,  fc: px4, features: paper, mode: gradient}
  - {name: paper-rollbias-pd,  dataset: params/datasets/paper-rollbias.yaml, fc: pd,  features: paper, mode: gradient}
  - {name: paper-rollbias-px4, dataset: params/datasets/paper-rollbias.yaml, fc: px4, features: paper, mode: gradient}
  # Stronger models on the broad task distribution, closed-form (ridge) last-layer adaptation.
  - {name: broad-state-pd,     dataset: params/datasets/broad.yaml, fc: pd,  features: state,          mode: closed_form}
  # px4: a linear model (no hidden layer; the meta-learned ridge prior is the whole map). The
  # PX4-like cascade is linear in these features, and the 40-40 network extrapolated its
  # velocity wrongly outside the training references: under best's own corrections its forecast
  # missed the simulator's by 12 cm (sd) across a weak roll bias's line, 1.4 s times the lateral
  # velocity, and the correction limit-cycled at 2 Hz; linear: 0.3 cm, no cycle, and the tuning
  # set 9-17 % lower under every estimate (docs/learning.md). PD's network stays: linear there
  # lost the tuning set (0.90 -> 1.06 cm).
  - {name: broad-state-px4,    dataset: params/datasets/broad.yaml, fc: px4, features: state,          mode: closed_form, hidden: []}
  - {name: broad-residual-pd,  dataset: params/datasets/broad.yaml, fc: pd,  features: paper_residual, mode: closed_form}
  - {name: broad-residual-px4, dataset: params/datasets/broad.yaml, fc: px4, features: paper_residual, mode: closed_form}
