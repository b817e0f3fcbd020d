# fault: the document is empty (only this comment)
