"""An attribute of a learner that is a field of one of its parts, so that the learner keeps SB3's flat attributes
while the parts hold what they own (``model.nsr_tau`` is ``model.handover.tau``)."""

from __future__ import annotations

from typing import Any


class Delegated:
    """
    ``nsr_tau = Delegated("handover", "tau")`` in a learner's class: ``model.nsr_tau`` reads and writes
    ``model.handover.tau``.

    SB3's ``load()`` sets a model's saved attributes, and its own keyword arguments, straight in ``__dict__``,
    where a delegated name is shadowed: :func:`adopt_flat_attributes` hands them to the parts.

    :param part: the learner's attribute that holds the part
    :param field: the part's attribute
    :param doc: the attribute's docstring
    """

    def __init__(self, part: str, field: str, doc: str | None = None) -> None:
        self.part, self.field, self.__doc__ = part, field, doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, learner: Any, owner: type | None = None) -> Any:
        return self if learner is None else getattr(getattr(learner, self.part), self.field)

    def __set__(self, learner: Any, value: Any) -> None:
        setattr(getattr(learner, self.part), self.field, value)


def delegated_names(learner_class: type) -> list[Delegated]:
    """The :class:`Delegated` attributes of ``learner_class`` and its bases."""
    found: dict[str, Delegated] = {}
    for cls in reversed(learner_class.__mro__):
        found.update({name: value for name, value in vars(cls).items() if isinstance(value, Delegated)})
    return list(found.values())


def adopt_flat_attributes(learner: Any) -> None:
    """Hand the values that ``load()`` put in ``learner.__dict__`` under a delegated name to their parts (a model
    saved before those parts existed, or ``load(nsr_tau=0.5)``)."""
    for delegated in delegated_names(type(learner)):
        if delegated.name in learner.__dict__:
            setattr(getattr(learner, delegated.part), delegated.field, learner.__dict__.pop(delegated.name))
