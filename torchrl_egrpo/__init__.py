"""torchrl_egrpo: EGR-PO (Huang et al., CoRL 2024) as TorchRL components."""

__version__ = "0.1.0"


def _drop_adroit_notice() -> None:
    """gymnasium-robotics prints a notice on import (through ``farama_notifications``) that its Adroit envs'
    rewards changed, asking for another version; no benchmark here uses Adroit, so the notice is dropped before
    anything of ours imports gymnasium_robotics."""
    try:
        from farama_notifications import notifications
    except ImportError:
        return
    robotics = notifications.get("gymnasium_robotics", {})
    for version in [v for v, text in robotics.items() if text.startswith("AdroitHand")]:
        del robotics[version]


_drop_adroit_notice()
