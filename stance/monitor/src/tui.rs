//! The live terminal view of `stance top` (ratatui): one block per instance, a table of its
//! processes and beside each row a sparkline of its main hop's p99 (plant end to end,
//! estimator compute, controller solve) over the last refreshes. `q`, Esc or
//! Ctrl-C quits.

use super::top::{COLUMNS, InstanceView, Monitor, cells};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::widgets::{Block, Borders, Paragraph, Row, Sparkline, Table};
use stance_loop::core::Failure;
use std::time::Duration;

/// Refresh period.
const REFRESH: Duration = Duration::from_millis(500);

/// Runs the view until a quit key.
pub fn run(instance: Option<&str>) -> Result<(), Failure> {
    let mut monitor = Monitor::new()?;
    let mut terminal =
        ratatui::try_init().map_err(|e| Failure::runtime(format!("terminal: {e}")))?;
    let result = (|| -> Result<(), Failure> {
        loop {
            let views = monitor.look(instance)?;
            terminal
                .draw(|f| draw(f, &views, &monitor, instance))
                .map_err(|e| Failure::runtime(format!("terminal: {e}")))?;
            if event::poll(REFRESH).map_err(|e| Failure::runtime(format!("terminal: {e}")))?
                && let Event::Key(k) =
                    event::read().map_err(|e| Failure::runtime(format!("terminal: {e}")))?
                && k.kind == KeyEventKind::Press
                && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                    || (k.code == KeyCode::Char('c')
                        && k.modifiers.contains(KeyModifiers::CONTROL)))
            {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    result
}

fn draw(f: &mut ratatui::Frame, views: &[InstanceView], m: &Monitor, only: Option<&str>) {
    let area = f.area();
    let [head, body] = Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(area);
    f.render_widget(
        Paragraph::new(format!(
            "stance top — {} loop(s){} — q quits",
            views.len(),
            only.map_or(String::new(), |i| format!(", instance {i}"))
        )),
        head,
    );
    if views.is_empty() {
        f.render_widget(Paragraph::new("no running stance loop (waiting)"), body);
        return;
    }
    let heights: Vec<Constraint> = views
        .iter()
        .map(|v| Constraint::Length(3 + v.rows.len() as u16 + v.others.len().min(3) as u16))
        .collect();
    let blocks = Layout::vertical(heights).split(body);
    for (v, rect) in views.iter().zip(blocks.iter()) {
        draw_instance(f, v, m, *rect);
    }
}

fn draw_instance(f: &mut ratatui::Frame, v: &InstanceView, m: &Monitor, rect: Rect) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(format!(" instance {} ", v.instance));
    let inner = block.inner(rect);
    f.render_widget(block, rect);
    let [left, right] =
        Layout::horizontal([Constraint::Min(40), Constraint::Length(32)]).areas(inner);
    let widths = [
        Constraint::Length(10),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(15),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(9),
        Constraint::Min(10),
    ];
    let mut rows: Vec<Row> = v.rows.iter().map(|r| Row::new(cells(r).to_vec())).collect();
    for p in v.others.iter().take(3) {
        rows.push(Row::new(vec![
            "(other)".to_string(),
            p.pid.to_string(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            format!("node `{}`", p.node),
        ]));
    }
    let table = Table::new(rows, widths)
        .header(Row::new(COLUMNS.to_vec()).style(Style::default().add_modifier(Modifier::BOLD)));
    f.render_widget(table, left);
    for (i, r) in v.rows.iter().enumerate() {
        let y = right.y + 1 + i as u16;
        if y >= right.y + right.height {
            break;
        }
        let data = m.history(&v.instance, r.role);
        let w = right.width as usize;
        let tail = &data[data.len().saturating_sub(w)..];
        f.render_widget(
            Sparkline::default().data(tail),
            Rect::new(right.x, y, right.width, 1),
        );
    }
}
