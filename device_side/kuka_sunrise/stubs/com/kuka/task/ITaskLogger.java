package com.kuka.task;

/** Stub [verify]: the task logger (the type of getLogger()); info/warn/error as KST uses them. */
public interface ITaskLogger {
    void info(String message);

    void warn(String message);

    void error(String message);
}
