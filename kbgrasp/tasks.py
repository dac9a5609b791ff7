"""The two manipulation tasks of the paper (Section VI-B)."""

from enum import Enum


class Task(str, Enum):
    """A task the knife is grasped for.

    ``DELIVERY``: the blade is grasped from the top and the knife is handed over.
    ``TOOL_USE``: the handle is wrapped from the side and the knife cuts.
    """

    DELIVERY = "delivery"
    TOOL_USE = "tool-use"


def parse_tasks(text: str) -> list[Task]:
    """Parse a comma-separated task list such as ``"delivery,tool-use"``.

    Raises:
        ValueError: a name is not one of the known tasks, or the list is empty.
    """
    names = [part.strip() for part in text.split(",") if part.strip()]
    if not names:
        raise ValueError("no task given; choose from: " + ", ".join(t.value for t in Task))
    tasks = []
    for name in names:
        try:
            task = Task(name)
        except ValueError:
            valid = ", ".join(t.value for t in Task)
            raise ValueError(f"unknown task {name!r}; choose from: {valid}") from None
        if task not in tasks:
            tasks.append(task)
    return tasks
