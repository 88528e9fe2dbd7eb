"""The robust loss of the emulator friction fits is recorded per machine (``loss_im``,
``loss_pmsm``), so the IM and AF-PMSM fitted with different losses merge without a conflict."""

from __future__ import annotations

from rptcal.bundle.build import merge_fragments
from rptcal.commands.fit_friction import fit_friction
from rptcal.io.fragment import read_fragment


def test_im_and_pmsm_with_different_losses_merge(tmp_path, datasets_dir):
    im, pmsm = tmp_path / "im.h5", tmp_path / "pmsm.h5"
    fit_friction([datasets_dir / "friction_emulator_im.parquet"], setup="emulator", output=im,
                 robust="huber")
    fit_friction([datasets_dir / "friction_emulator_pmsm.parquet"], setup="emulator",
                 output=pmsm)
    frags = [read_fragment(im, kind="friction"), read_fragment(pmsm, kind="friction")]
    for frag, comp, loss in ((frags[0], "im", "huber"), (frags[1], "pmsm", "linear")):
        for runner in ("runner1", "runner2"):
            attrs = frag.group(f"/friction/emulator/{runner}").attrs
            assert attrs[f"loss_{comp}"] == loss and "loss" not in attrs
    merged = merge_fragments(frags).tree  # a shared 'loss' attribute used to conflict here
    attrs = merged["/friction/emulator/runner1"].attrs
    assert (attrs["loss_im"], attrs["loss_pmsm"]) == ("huber", "linear")


def test_both_machines_in_one_call_record_both_losses(tmp_path, datasets_dir):
    out = tmp_path / "both.h5"
    fit_friction([datasets_dir / "friction_emulator_im.parquet",
                  datasets_dir / "friction_emulator_pmsm.parquet"], setup="emulator",
                 output=out, robust="soft_l1")
    attrs = read_fragment(out).group("/friction/emulator/runner2").attrs
    assert attrs["loss_im"] == attrs["loss_pmsm"] == "soft_l1" and "loss" not in attrs
