"""The paper's competitors, agents of the same interface as O-RAAC (``tinyoraac.agent``): WCPG and O-WCPG
(``wcpg``: a Gaussian critic; O-WCPG adds O-RAAC's VAE and perturbation actor) and BEAR (``bear``)."""
