"""How agents are trained and evaluated: the offline loop of Algorithm 1 (``loop``) and its checkpoints
(``checkpoint``), the off-policy loop of Section 4.1 (``online``) with its replay buffer (``replay``), several seeds
in lockstep (``population``; offline: ``population_offline``) and batched rollouts (``evaluate``). Any agent of
``tinyoraac.agent`` fits each."""
