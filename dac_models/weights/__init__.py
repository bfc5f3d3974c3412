"""Weights, in one room: every checkpoint read, write and check, the released networks, and the
shipped models, package data beside these modules: the default (indoor) ``dac_r18_synthetic``
(``README.md`` here is its model card) and the outdoor ``dac_outdoor_synthetic`` (model card
``dac_outdoor_synthetic.md``), each a ``.safetensors`` + ``.json`` pair.

Modules: ``checkpoint`` (our checkpoints and shipped weights: read, write, validate),
``loading`` (``dac_models.load``: one name or path -> a model), ``pretrained`` (the table of
released weights, ``PretrainedCfg``), ``hub`` (Hugging Face downloads, checksums, the offline
rules), ``official`` and ``official_config`` (the authors' checkpoints and configs in our modules).
"""
