"""The files: TOML reading with typed tables (:mod:`~daejnea.config.toml`), the one declaration of each
parameter (:mod:`~daejnea.config.schema`), and the provenance record that plans and runs carry
(:mod:`~daejnea.config.provenance`)."""
