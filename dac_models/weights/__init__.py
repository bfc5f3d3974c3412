"""Package data: the shipped default model (``dac_r18_synthetic.safetensors`` + ``.json``).

See ``README.md`` here (the model card) and :func:`dac_models.infer.default_weights_path`.
"""
