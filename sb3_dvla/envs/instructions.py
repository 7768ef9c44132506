"""Task instructions: one per Meta-World v3 task (all 50) and per Fetch task, written for this project, each with
three paraphrases held out of training; and the small word vocabulary that turns them into token ids.

Shape legend: ``L`` instruction length in tokens (:data:`MAX_TOKENS`).

- :data:`INSTRUCTIONS`: task name (``"reach-v3"``, ``"FetchPush"``) -> ``(instruction, paraphrases)``. Training
  (demos, SFT, RL) sees only ``instruction``; ``paraphrases`` are for the held-out language test.
- :data:`PHRASINGS`: task name -> three more training phrasings, which SFT may show in place of the instruction
  (``SFTConfig.instruction_phrasings``, :class:`sb3_dvla.encoders.rephrase.Rephrase`); never a paraphrase.
- :func:`tokenize`: lower-case words (letters only) -> ``(L,)`` int64 ids from :data:`VOCABULARY`, padded with
  ``PAD = 0``; a word outside the vocabulary is ``UNK = 1``.
- :data:`VOCABULARY` holds every word of the instructions *and* of the paraphrases, so a held-out paraphrase
  tokenises without ``UNK``; a learned embedding of a word that only paraphrases use is never trained (a frozen
  pretrained embedding, such as wordllama's, is). The phrasings' own words (:data:`PHRASING_WORDS`) take ids after
  it, so adding phrasings changed no id, no observation space and no saved model.
"""

from __future__ import annotations

import re

import numpy as np

MAX_TOKENS = 16  #: ``L``, the fixed token length of an instruction (the longest one is shorter)
PAD, UNK = 0, 1

_MW: dict[str, tuple[str, tuple[str, str, str]]] = {
    "assembly": (
        "put the ring onto the peg",
        ("place the round nut over the peg", "slide the ring down onto the peg", "fit the nut onto the vertical peg"),
    ),
    "basketball": (
        "put the ball into the hoop",
        ("dunk the ball in the basket", "drop the ball through the hoop", "score by placing the ball in the hoop"),
    ),
    "bin-picking": (
        "move the cube from one bin to the other bin",
        (
            "pick the block up and drop it in the other bin",
            "transfer the cube between the two bins",
            "carry the cube over to the second bin",
        ),
    ),
    "box-close": (
        "put the lid on the box",
        ("close the box with its lid", "place the cover onto the box", "cap the box with the lid"),
    ),
    "button-press-topdown": (
        "press the button from the top",
        ("push the button down from above", "press down on the button", "hit the button from overhead"),
    ),
    "button-press-topdown-wall": (
        "press the button from the top behind the wall",
        (
            "push the button down from above past the wall",
            "reach over the wall and press the button down",
            "press down on the button beyond the wall",
        ),
    ),
    "button-press": (
        "press the button on the wall",
        ("push the button forward", "press the button in front of you", "push in the button on the panel"),
    ),
    "button-press-wall": (
        "press the button behind the wall",
        (
            "push the button that sits past the wall",
            "go around the wall and press the button",
            "press in the button beyond the wall",
        ),
    ),
    "coffee-button": (
        "press the button on the coffee machine",
        (
            "push the coffee machine button",
            "start the coffee machine with its button",
            "hit the button of the coffee maker",
        ),
    ),
    "coffee-pull": (
        "pull the mug away from the coffee machine",
        (
            "slide the cup back from the coffee maker",
            "draw the mug out from under the machine",
            "move the mug away from the coffee maker",
        ),
    ),
    "coffee-push": (
        "push the mug under the coffee machine",
        (
            "slide the cup beneath the coffee maker",
            "move the mug into the coffee machine",
            "shove the mug under the machine spout",
        ),
    ),
    "dial-turn": ("turn the dial", ("rotate the knob", "spin the dial around", "twist the dial to turn it")),
    "disassemble": (
        "take the ring off the peg",
        ("lift the nut off the peg", "remove the ring from the peg", "pull the round nut off the peg"),
    ),
    "door-close": ("close the door", ("shut the door", "push the door closed", "swing the door shut")),
    "door-lock": (
        "lock the door by turning the lock",
        ("turn the lock to lock the door", "rotate the door lock down", "twist the knob to lock the door"),
    ),
    "door-open": ("open the door", ("pull the door open", "swing the door open", "open up the door by its handle")),
    "door-unlock": (
        "unlock the door by turning the lock",
        ("turn the lock to unlock the door", "rotate the door lock up", "twist the knob to unlock the door"),
    ),
    "hand-insert": (
        "move your hand into the hole",
        ("put the gripper into the hole", "reach down into the hole", "insert the hand in the opening"),
    ),
    "drawer-close": (
        "close the drawer",
        ("push the drawer shut", "slide the drawer closed", "push the drawer back in"),
    ),
    "drawer-open": (
        "open the drawer",
        ("pull the drawer out", "slide the drawer open", "pull the drawer open by its handle"),
    ),
    "faucet-open": (
        "turn the faucet on",
        ("rotate the tap handle to open it", "open the faucet", "twist the faucet handle open"),
    ),
    "faucet-close": (
        "turn the faucet off",
        ("rotate the tap handle to close it", "close the faucet", "twist the faucet handle shut"),
    ),
    "hammer": (
        "hammer the nail into the wall",
        (
            "use the hammer to drive the nail in",
            "pick up the hammer and hit the nail",
            "knock the nail in with the hammer",
        ),
    ),
    "handle-press-side": (
        "press the handle down from the side",
        ("push the side handle down", "press down on the handle sideways", "push the lever down from its side"),
    ),
    "handle-press": (
        "press the handle down",
        ("push the handle down", "press down on the lever", "push the handle to the bottom"),
    ),
    "handle-pull-side": (
        "pull the handle up from the side",
        ("lift the side handle up", "pull up on the handle sideways", "raise the lever from its side"),
    ),
    "handle-pull": (
        "pull the handle up",
        ("lift the handle up", "pull up on the lever", "raise the handle to the top"),
    ),
    "lever-pull": ("pull the lever up", ("lift the lever", "raise the lever arm", "pull the lever arm upward")),
    "pick-place-wall": (
        "pick up the puck and place it at the goal past the wall",
        (
            "lift the puck over the wall to the target",
            "carry the puck across the wall to the goal",
            "grab the puck and put it at the target behind the wall",
        ),
    ),
    "pick-out-of-hole": (
        "pick the peg out of the hole",
        ("lift the peg up out of the hole", "pull the peg from the hole", "take the peg out of its hole"),
    ),
    "pick-place": (
        "pick up the puck and place it at the goal",
        (
            "lift the puck and put it on the target",
            "grab the puck and move it to the goal",
            "carry the puck over to the target",
        ),
    ),
    "plate-slide": (
        "slide the plate into the goal",
        ("push the plate forward into the net", "slide the plate to the target", "move the plate into the goal"),
    ),
    "plate-slide-side": (
        "slide the plate sideways into the goal",
        (
            "push the plate to the side into the net",
            "slide the plate across into the goal",
            "move the plate sideways to the target",
        ),
    ),
    "plate-slide-back": (
        "slide the plate back out of the goal",
        ("pull the plate back from the net", "slide the plate out toward you", "draw the plate back from the goal"),
    ),
    "plate-slide-back-side": (
        "slide the plate back out of the goal sideways",
        (
            "pull the plate out of the net to the side",
            "slide the plate back across",
            "draw the plate sideways out of the goal",
        ),
    ),
    "peg-insert-side": (
        "insert the peg into the hole from the side",
        (
            "push the peg sideways into the hole",
            "slide the peg into the side hole",
            "put the peg into the hole in the wall",
        ),
    ),
    "peg-unplug-side": (
        "unplug the peg from the side",
        ("pull the peg out sideways", "slide the peg out of the side hole", "remove the peg from the wall"),
    ),
    "soccer": (
        "kick the ball into the goal",
        ("push the ball into the net", "score the ball in the goal", "roll the ball into the goal"),
    ),
    "stick-push": (
        "use the stick to push the box",
        (
            "grab the stick and push the box with it",
            "push the box forward using the stick",
            "move the box by pushing it with the stick",
        ),
    ),
    "stick-pull": (
        "use the stick to pull the box",
        (
            "grab the stick and pull the box with it",
            "pull the box back using the stick",
            "drag the box toward you with the stick",
        ),
    ),
    "push": (
        "push the puck to the goal",
        ("slide the puck to the target", "shove the puck over to the goal", "move the puck along to the target"),
    ),
    "push-wall": (
        "push the puck around the wall to the goal",
        (
            "slide the puck past the wall to the target",
            "move the puck around the wall to the goal",
            "shove the puck beyond the wall to the target",
        ),
    ),
    "push-back": (
        "push the puck back to the goal",
        (
            "slide the puck backward to the target",
            "pull the puck back to the goal",
            "move the puck back toward the target",
        ),
    ),
    "reach": (
        "reach the goal position",
        ("move the hand to the target", "put the gripper at the goal", "go to the target point"),
    ),
    "reach-wall": (
        "reach the goal position past the wall",
        (
            "move the hand over the wall to the target",
            "reach around the wall to the goal",
            "put the gripper at the target beyond the wall",
        ),
    ),
    "shelf-place": (
        "place the block on the shelf",
        ("put the cube on the shelf", "lift the block onto the shelf", "set the cube onto the shelf"),
    ),
    "sweep-into": (
        "sweep the puck into the hole",
        ("brush the puck into the hole", "push the puck sideways into the hole", "slide the puck into the opening"),
    ),
    "sweep": (
        "sweep the puck off the table",
        ("brush the puck off the edge", "push the puck off the side of the table", "slide the puck off the table edge"),
    ),
    "window-open": (
        "slide the window open",
        ("open the window", "push the window open sideways", "slide the window to open it"),
    ),
    "window-close": (
        "slide the window closed",
        ("close the window", "push the window shut sideways", "slide the window to close it"),
    ),
}
_FETCH: dict[str, tuple[str, tuple[str, str, str]]] = {
    "FetchReach": (
        "reach the goal position",
        ("move the gripper to the target", "put the hand at the goal", "go to the target point"),
    ),
    "FetchPush": (
        "push the block to the goal",
        (
            "slide the cube to the target",
            "shove the block over to the goal",
            "move the cube along the table to the target",
        ),
    ),
    "FetchPickAndPlace": (
        "pick up the block and place it at the goal",
        (
            "lift the cube and put it on the target",
            "grab the block and move it to the goal",
            "carry the cube to the target position",
        ),
    ),
    "FetchSlide": (
        "slide the puck to the goal",
        (
            "hit the puck so it slides to the target",
            "send the puck gliding to the goal",
            "slide the puck along the table to the target",
        ),
    ),
}
#: task name -> (the training instruction, three held-out paraphrases)
INSTRUCTIONS: dict[str, tuple[str, tuple[str, str, str]]] = {
    **{f"{name}-v3": entry for name, entry in _MW.items()},
    **_FETCH,
}

# Three more *training* phrasings per task, for SFT's instruction augmentation (``SFTConfig.instruction_phrasings``):
# each is at least two words (edit distance) from every held-out paraphrase of its task (tests/test_phrasings.py).
# Tasks that share an instruction share their phrasings (reach-v3, FetchReach).
_MW_PHRASINGS: dict[str, tuple[str, str, str]] = {
    "assembly": (
        "get the ring and lower it over the peg",
        "place the ring on top of the peg",
        "move the ring to the peg and put it on",
    ),
    "basketball": (
        "grab the ball and put it in the hoop",
        "take the ball to the hoop and let it go",
        "lift the ball and place it into the hoop",
    ),
    "bin-picking": (
        "take the cube out of its bin and put it in the other bin",
        "move the block to the other bin",
        "pick up the cube and place it in the other bin",
    ),
    "box-close": (
        "pick up the lid and put it on the box",
        "move the lid onto the box",
        "take the lid and place it on top of the box",
    ),
    "button-press-topdown": (
        "press the button down from the top",
        "push down the button from the top",
        "press the top button down",
    ),
    "button-press-topdown-wall": (
        "press the button from the top on the far side of the wall",
        "push down the button behind the wall",
        "press the button behind the wall from the top",
    ),
    "button-press": ("press the button in the wall", "push the wall button", "press on the button in the wall"),
    "button-press-wall": (
        "push the button behind the wall",
        "press the button on the far side of the wall",
        "reach past the wall and press the button",
    ),
    "coffee-button": (
        "push the button on the coffee machine",
        "on the coffee machine press the button",
        "press the machine button for coffee",
    ),
    "coffee-pull": (
        "pull the mug out from the coffee machine",
        "take the mug away from the machine",
        "move the mug back away from the coffee machine",
    ),
    "coffee-push": (
        "push the mug until it is under the machine",
        "move the mug under the machine",
        "put the mug under the coffee machine",
    ),
    "dial-turn": ("turn the dial all the way around", "give the dial a turn", "turn the knob on the dial"),
    "disassemble": (
        "pull the ring off the peg",
        "take the ring up and off the peg",
        "remove the ring from on top of the peg",
    ),
    "door-close": ("push the door to close it", "close the open door", "move the door until it is closed"),
    "door-lock": ("move the lock down so the door is locked", "lock the door with the lock", "lock the door"),
    "door-open": ("pull the door to open it", "open the closed door", "move the door until it is open"),
    "door-unlock": ("move the lock up so the door is unlocked", "unlock the door with the lock", "unlock the door"),
    "hand-insert": ("put your hand into the hole", "move the hand down into the hole", "place your hand in the hole"),
    "drawer-close": ("push the drawer to close it", "close the open drawer", "push on the drawer until it is closed"),
    "drawer-open": ("pull the drawer to open it", "open the closed drawer", "pull the drawer out by the handle"),
    "faucet-open": ("turn the faucet handle to open it", "turn on the faucet", "open the faucet by turning it"),
    "faucet-close": ("turn the faucet handle to close it", "turn off the faucet", "close the faucet by turning it"),
    "hammer": (
        "use the hammer to hit the nail into the wall",
        "take the hammer and hammer the nail in",
        "hammer in the nail",
    ),
    "handle-press-side": (
        "push the handle down from the side",
        "press down the handle from its side",
        "press the handle down on its side",
    ),
    "handle-press": ("press down the handle", "push down on the handle", "press the handle all the way down"),
    "handle-pull-side": (
        "pull up the handle from the side",
        "pull the handle up on its side",
        "pull the handle upward from its side",
    ),
    "handle-pull": ("pull up the handle", "pull the handle upward", "pull the handle all the way up"),
    "lever-pull": ("push the lever up", "move the lever up", "pull the lever all the way up"),
    "pick-place-wall": (
        "pick the puck up and put it at the goal behind the wall",
        "bring the puck over the wall to the goal",
        "take the puck past the wall and place it at the goal",
    ),
    "pick-out-of-hole": (
        "get the peg out of the hole",
        "pull the peg up and out of the hole",
        "pick up the peg from the hole",
    ),
    "pick-place": (
        "pick the puck up and put it at the goal",
        "take the puck and place it at the goal",
        "move the puck up and over to the goal",
    ),
    "plate-slide": (
        "push the plate until it is in the goal",
        "slide the plate forward to the goal",
        "move the plate forward to the goal",
    ),
    "plate-slide-side": (
        "push the plate sideways into the goal",
        "slide the plate into the goal from the side",
        "move the plate to the side and into the goal",
    ),
    "plate-slide-back": (
        "pull the plate back out of the goal",
        "slide the plate out of the goal",
        "move the plate back out of the goal",
    ),
    "plate-slide-back-side": (
        "pull the plate out of the goal sideways",
        "slide the plate out of the goal to the side",
        "move the plate back out of the goal sideways",
    ),
    "peg-insert-side": (
        "push the peg into the hole from the side",
        "put the peg in the hole on the side",
        "insert the peg in the hole sideways",
    ),
    "peg-unplug-side": (
        "pull the peg out from the side",
        "unplug the peg sideways",
        "take the peg out of the hole from the side",
    ),
    "soccer": ("push the ball until it is in the goal", "kick the ball at the goal", "move the ball to the goal"),
    "stick-push": (
        "push the box with the stick",
        "take the stick and use it to push the box",
        "pick up the stick and push the box",
    ),
    "stick-pull": (
        "pull the box with the stick",
        "take the stick and use it to pull the box",
        "pick up the stick and pull the box",
    ),
    "push": (
        "push the puck to the goal position",
        "push the puck all the way to the goal",
        "move the puck to the goal",
    ),
    "push-wall": (
        "push the puck past the wall to the goal",
        "push the puck around the wall",
        "get the puck past the wall and to the goal",
    ),
    "push-back": (
        "push the puck back toward the goal",
        "move the puck backward until it is at the goal",
        "push the puck backward to the goal",
    ),
    "reach": ("reach for the goal", "move your hand to the goal position", "reach to the goal"),
    "reach-wall": (
        "reach the goal behind the wall",
        "reach over the wall to the goal position",
        "move your hand past the wall to the goal",
    ),
    "shelf-place": (
        "put the block up on the shelf",
        "pick up the block and place it on the shelf",
        "move the block up to the shelf",
    ),
    "sweep-into": (
        "sweep the puck into the hole in the table",
        "push the puck until it falls in the hole",
        "move the puck to the hole",
    ),
    "sweep": ("sweep the puck off the side", "push the puck off the table", "move the puck off the table"),
    "window-open": (
        "open the window by sliding it",
        "slide the window until it is open",
        "push on the window until it opens",
    ),
    "window-close": ("close the window by sliding it", "slide the window shut", "push on the window until it closes"),
}
_FETCH_PHRASINGS: dict[str, tuple[str, str, str]] = {
    "FetchReach": _MW_PHRASINGS["reach"],  # reach-v3's instruction, so its phrasings
    "FetchPush": (
        "push the block to the goal position",
        "push the block all the way to the goal",
        "move the block to the goal",
    ),
    "FetchPickAndPlace": (
        "pick the block up and put it at the goal",
        "take the block and place it at the goal",
        "move the block up and over to the goal",
    ),
    "FetchSlide": (
        "slide the puck to the goal position",
        "push the puck so it slides to the goal",
        "slide the puck over to the goal",
    ),
}
#: task name -> three training phrasings beside the instruction (never a held-out paraphrase)
PHRASINGS: dict[str, tuple[str, str, str]] = {
    **{f"{name}-v3": entry for name, entry in _MW_PHRASINGS.items()},
    **_FETCH_PHRASINGS,
}


def words(text: str) -> list[str]:
    """The lower-case words of ``text`` (letters only)."""
    return re.findall(r"[a-z]+", text.lower())


def _vocabulary() -> dict[str, int]:
    texts = [t for instruction, paraphrases in INSTRUCTIONS.values() for t in (instruction, *paraphrases)]
    ordered = sorted({w for t in texts for w in words(t)})
    return {w: i + 2 for i, w in enumerate(ordered)}  # 0: PAD, 1: UNK


VOCABULARY: dict[str, int] = _vocabulary()  #: word -> id (ids from 2; ``PAD = 0``, ``UNK = 1``)


def _phrasing_words() -> dict[str, int]:
    texts = [t for phrasings in PHRASINGS.values() for t in phrasings]
    ordered = sorted({w for t in texts for w in words(t)} - set(VOCABULARY))
    return {w: i + len(VOCABULARY) + 2 for i, w in enumerate(ordered)}


#: the words only :data:`PHRASINGS` use -> ids after :data:`VOCABULARY`'s (an observation never holds them: the
#: envs show the instruction or a paraphrase, so the observation space and every saved model keep their size)
PHRASING_WORDS: dict[str, int] = _phrasing_words()
PHRASING_VOCABULARY: dict[str, int] = VOCABULARY | PHRASING_WORDS  #: every word SFT's augmentation may show
N_WORDS = len(VOCABULARY) + 2  #: rows of an instruction embedding: the vocabulary, ``PAD`` and ``UNK``
N_WORDS_PHRASINGS = N_WORDS + len(PHRASING_WORDS)  #: ... and the phrasings' own words


def training_texts(task: str) -> tuple[str, ...]:
    """Every text SFT's instruction augmentation may show for ``task``: its instruction, then its
    :data:`PHRASINGS`.

    :raises KeyError: for a task without an instruction, naming the known ones.
    """
    return (instruction(task), *PHRASINGS[task])


def instruction(task: str, paraphrase: int | None = None) -> str:
    """The training instruction of ``task`` (``paraphrase=None``) or its held-out paraphrase ``0..2``.

    :raises KeyError: for a task without an instruction, naming the known ones.
    """
    if task not in INSTRUCTIONS:
        raise KeyError(f"no instruction for task {task!r}; known: {sorted(INSTRUCTIONS)}")
    text, paraphrases = INSTRUCTIONS[task]
    return text if paraphrase is None else paraphrases[paraphrase]


def tokenize(text: str, length: int = MAX_TOKENS, phrasings: bool = False) -> np.ndarray:
    """``(L,)`` int64 token ids of ``text``, padded with ``PAD``; with ``phrasings``, the words of
    :data:`PHRASING_WORDS` have their ids too (else they are ``UNK``).

    :raises ValueError: if the text has more than ``length`` words.
    """
    vocabulary = PHRASING_VOCABULARY if phrasings else VOCABULARY
    ids = [vocabulary.get(w, UNK) for w in words(text)]
    if len(ids) > length:
        raise ValueError(f"instruction of {len(ids)} words exceeds {length} tokens: {text!r}")
    return np.array(ids + [PAD] * (length - len(ids)), dtype=np.int64)
