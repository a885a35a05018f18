# The evaluator's variants: a Tracker method (params/companion.yaml), the predictor it uses and
# the model it adapts in flight. `{fc}` is the FC profile flown; models by fault family follow
# the paper, which trained its thrust faults (Table I) and its roll biases (experiments) apart.
variants:
  baseline:     {method: none}
  paper:        {method: paper, predictor: model,
                 model: {thrust: "paper-table1-{fc}", bias: "paper-rollbias-{fc}", wind: "paper-table1-{fc}"}}
  no_predictor: {method: no_predictor}
  no_meta:      {method: paper, predictor: random_init,
                 model: {thrust: "paper-table1-{fc}", bias: "paper-rollbias-{fc}", wind: "paper-table1-{fc}"}}
  no_relearn:   {method: paper, predictor: model, relearn: false,
                 model: {thrust: "paper-table1-{fc}", bias: "paper-rollbias-{fc}", wind: "paper-table1-{fc}"}}
  oracle_paper: {method: paper, predictor: oracle}
  oracle_best:  {method: best, predictor: oracle}
  best:         {method: best, predictor: model, model: "broad-state-{fc}"}
