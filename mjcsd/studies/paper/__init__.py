"""The paper's reproduction as one study: every experiment of the paper at once, and which of its
conclusions hold under which of the choices it leaves open (`factorial`, `claims`)."""
