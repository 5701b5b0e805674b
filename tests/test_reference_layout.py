"""The control laws read the guidance's reference row with offsets of their own
(control/laws/base.py): both layouts must agree, offset for offset."""
from ucat_twin.control import guidance
from ucat_twin.control.laws import base


def test_the_laws_reference_row_is_the_guidance_ref_layout():
    assert (base.R_ETA_P, base.R_ETA_D, base.R_ETA_D_DOT, base.R_ETA_D_DDOT, base.R_SIZE) == (
        guidance.REF.offset("eta_p"), guidance.REF.offset("eta_d"), guidance.REF.offset("eta_d_dot"),
        guidance.REF.offset("eta_d_ddot"), guidance.REF.size)
