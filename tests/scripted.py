"""A VLM that replies from a list, for tests of prompts, re-asks and the loop (a real BaseVLM, no network)."""

from zsip.vlm.base import BaseVLM, ProviderReply


class Scripted(BaseVLM):
    """Replies from a list, in order; records every request and the typed question it rendered."""

    provider = "scripted"
    free = True

    def __init__(self, replies):
        super().__init__("scripted")
        self.replies, self.requests, self.questions = list(replies), [], []

    def _send(self, messages, *, json_schema, temperature, max_tokens, question=None):
        self.requests.append(messages)
        self.questions.append(question)
        return ProviderReply(self.replies.pop(0), None, None, "scripted")
