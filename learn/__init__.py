"""Setup sweeps and the learned inverse setup map (built on :mod:`replay`, which never imports this)."""
